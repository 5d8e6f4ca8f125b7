# tests for bank (one binary per unit)
