"""Planning stage (thesis chapter 7.1-7.4): the CMA-ES informative path planner, its objective,
the kinematic walk of candidates, the planner system and its worker, and the fast measurement
model for planner studies."""
