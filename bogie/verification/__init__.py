"""Verification: the monolithic reference, the validation table against the thesis and the Ecos runner."""
