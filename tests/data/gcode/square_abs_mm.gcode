; 20 mm square perimeter: absolute positions (G90), absolute extrusion (M82), millimetres
G21 ; millimetres
G90 ; absolute positions
M82 ; absolute E
G92 E0
G0 X10 Y10 Z5 F3000 ; travel above the start corner
G1 Z1 F600 ; down to the layer
G1 X30 Y10 E1 F1200
G1 X30 Y30 E2
G1 X10 Y30 E3
G1 X10 Y10 E4
G1 E3.5 F1800 ; retract, no motion
G0 Z5 F3000 ; lift
