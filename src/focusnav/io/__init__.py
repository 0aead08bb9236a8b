"""focusnav.io"""
