"""The HTTP edge: the one layer every request passes before FastAPI (:mod:`.edge`: methods, body limits, security
headers, request id, metrics and access line) and the direct dispatch of the compute routes. It knows the routes
only as the app's route table."""
