"""The controller's models: the pendulum (hil.models.pendulum), rigid-body dynamics of URDF arms
(pinocchio, hil.models.rigid_body), the packaged robots' URDFs (hil.models.robots) and the matched
disturbances rho(t) of the chain (1) (hil.models.disturbances)."""
