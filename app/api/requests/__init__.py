"""Reading requests: the contract's models (requests and answers), the compute bodies (JSON or ``.npy``, big
ones in worker processes), the robot and token a request names, its planning scene, the 422 of a body that
does not fit, and the named request examples."""
