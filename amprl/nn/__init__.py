"""Networks and running normalisers (torch)."""
