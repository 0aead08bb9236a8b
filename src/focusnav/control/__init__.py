"""focusnav.control"""
