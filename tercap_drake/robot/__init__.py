"""The robot and its world: the HEBI Daisy's kinematics (shared by simulation and hardware), its
Drake model, the simulated plant with its contact geometry, terrain scenarios and materials."""
