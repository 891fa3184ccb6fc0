"""Writing answers: the one serialiser of typed answers (JSON or ``.npy``), sent in pieces, and the budget of
answer bytes admitted and not yet sent."""
