; The same square as square_abs_mm.gcode, written with relative positions (G91) and
; relative extrusion (M83), in inches: every number equal, every length 25.4 times larger.
G20 ; inches
G91 ; relative positions (and, per Marlin, relative E)
M83 ; relative E
G0 X10 Y10 Z5 F3000 ; travel above the start corner
G1 Z-4 F600 ; down to the layer
G1 X20 E1 F1200
G1 Y20 E1
G1 X-20 E1
G1 Y-20 E1
G1 E-0.5 F1800 ; retract, no motion
G0 Z4 F3000 ; lift
