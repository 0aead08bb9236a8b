"""focusnav.perception"""
