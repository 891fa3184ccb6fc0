"""The HTTP edge: the middlewares every request passes (methods, body limits, security headers, request id and
metrics) and the direct dispatch of the compute routes. It knows the routes only as the app's route table."""
