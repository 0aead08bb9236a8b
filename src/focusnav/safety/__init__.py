"""focusnav.safety"""
