"""``vehest batch``: fleet logs in, per-trip outputs and fleet tables out; safe to rerun, to
kill and to overlap (DESIGN.md section 1; issue 8)."""
