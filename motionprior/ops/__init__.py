"""Maths on poses shared by every stage: SO(3) maps (`so3`), forward kinematics (`kinematics`)."""
