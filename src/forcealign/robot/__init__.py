"""Driving a real arm: a KUKA iiwa and a wrist F/T sensor over Drake's LCM messages.

:mod:`forcealign.robot.lcm` is the robot side (:class:`LcmRobot`, a
:class:`forcealign.control.robot.Robot` the fastening loop runs on) and
:mod:`forcealign.robot.config` the channels, rates and limits. Nothing here imports the
simulator; the simulated driver and sensor that speak the same messages, for
hardware-in-the-loop tests and rehearsals, are :mod:`forcealign.sim.station`.
"""
