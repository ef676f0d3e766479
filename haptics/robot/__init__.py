"""The SIA5-class 7-DOF arm: one description that gives the MuJoCo body tree and pinocchio model."""
