# tests for build (one binary per unit)
