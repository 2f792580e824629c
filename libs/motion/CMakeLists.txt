# Field algebra, the regression motion model and the phantom.
