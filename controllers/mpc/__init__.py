"""Linear MPC on the identified models: the controller, its QP, batched and task-space forms."""
