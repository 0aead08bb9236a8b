"""focusnav.sim"""
