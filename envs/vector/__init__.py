"""Native vector envs: N MuJoCo worlds of one model stepped in one C call
(Gymnasium's ``vector_entry_point`` of every ctrlgym env id; :mod:`.base`)."""
