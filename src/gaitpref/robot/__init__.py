"""The Pupper v3 itself: its MJCF and figures (`model`), orientation kinematics (`kinematics`)
and the 36-float observation frame its controller builds (`frame`). The lowest layer: may
import only `errors` (tests/core/test_import_layers.py keeps every package's imports pointing
down its layers)."""
