"""The curve values: B-splines, NURBS as read and written, arc length along them."""
