"""The thesis's dynamic task allocation (its chapter 3): memory, dispatch, the relay protocol
and the energy robots of its future work."""
