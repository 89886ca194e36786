"""deform"""
