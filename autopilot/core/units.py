"""Unit conversions at the edges: JSBSim's feet, slugs and Rankine to SI."""

#: Metres per foot (exact).
FT_TO_M = 0.3048
#: Feet per metre.
M_TO_FT = 1.0 / FT_TO_M
#: kg/m³ per slug/ft³.
SLUGFT3_TO_KGM3 = 515.3788183931961
#: Rankine degrees per kelvin.
RANKINE_PER_KELVIN = 1.8
