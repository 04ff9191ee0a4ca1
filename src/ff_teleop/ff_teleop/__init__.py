"""Tele-operation of a free-floating manipulator: Twist commands to joint rates."""
