"""Visuo-tactile manipulation policies (TARS) in MuJoCo; also the ``tars`` command line."""
