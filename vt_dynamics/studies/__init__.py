"""
Studies and reports on the model: the paper's Section 4, parameter sweeps, the P2 case.

They use :mod:`vt_dynamics.model` and :mod:`vt_dynamics.engine` and write tables and Markdown;
no ROS.
"""
