# tests for mesh (one binary per unit)
