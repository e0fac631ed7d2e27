; Arcs in the XY plane, millimetres, absolute positions, relative extrusion.
G21
G90
M83
G0 X10 Y0 Z0.5 F3000
G3 X0 Y10 I-10 J0 E1 F600 ; CCW quarter circle, centre (0, 0), r 10
G2 X-10 Y20 I0 J10 E1 ; CW quarter circle, centre (0, 20), r 10
G3 X-30 Y20 R10 E1 ; CCW half circle by radius, centre (-20, 20), r 10
G2 X-30 Y40 R20 E1 ; CW shorter arc (60 deg) by radius, r 20
G3 X-30 Y60 R-20 E1 ; CCW longer arc (300 deg) by negative radius, r 20
G2 X-30 Y60 I10 J0 E1 ; CW full circle, centre (-20, 60), r 10
