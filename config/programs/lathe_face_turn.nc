%
O0200 (LATHE: FACING AND TURNING AT CONSTANT SURFACE SPEED)
(Fanuc G-code system A: X in diameter, G99 feed per revolution, G50 S spindle clamp)
(stock: diameter 60 mm, face at Z0)
N10 G18 G21 G40 G99
N20 T0101
N30 G50 S3000
N40 G96 S180 M3
N50 G0 X64 Z2 M8
N60 Z0
N70 G1 X-1.6 F0.15 (facing to the centre: the spindle reaches the G50 clamp)
N80 G0 Z2
N90 X56
N100 G1 Z-40 F0.2 (turning, first pass)
N110 X60
N120 G0 Z2
N130 X52
N140 G1 Z-25 (second pass)
N150 G2 X56 Z-27 R2 (a 2 mm radius into the shoulder)
N160 G1 X60
N170 G0 X100 Z50 M9
N180 G97 S500
N190 M5
N200 M30
%
