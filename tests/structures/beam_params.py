"""The slender cantilever of the verification tests: L/H = 20, ν = 0 (plane strain = EB)."""

L, H = 1.0, 0.05  # m
E, NU, RHO = 1.0e7, 0.0, 1000.0  # Pa, -, kg/m³
