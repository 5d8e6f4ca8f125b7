// Cantilever box beam for the convergence test (tests/unit/builder/convergence_test.cc).
//
// Length L = 1 m along x, square section b x t = 0.1 m x 0.1 m centred on the x axis (L/t = 10: slender enough
// for beam theory, stubby enough that the Timoshenko shear term matters at the 1% level). Unstructured P1 tets.
//
//   gmsh -3 cantilever.geo -setnumber h 0.05 -format msh22 -o beam.msh -v 0
//
// h is the target element size in m, set as the size at the corner points. `-clmax H` (a cap on every size) or
// `-clscale s` work too, as long as the geo sets no Mesh.CharacteristicLengthMax of its own (it would override
// -clmax). Physical groups, with distinct numbers because tensorhap keeps surface and volume tags in one namespace:
//   surface 1 "clamp": the face x = 0 (to be fixed)
//   surface 2 "tip":   the face x = L (loaded)
//   volume 10 "beam":  the tets (with physical groups present, gmsh saves only physical entities)

DefineConstant[ h = {0.05, Min 0.001, Max 1, Name "Parameters/mesh size h (m)"} ];
L = 1.0;
b = 0.1;  // width (y)
t = 0.1;  // height (z): the load and the deflection are along z

Point(1) = {0, -b / 2, -t / 2, h};
Point(2) = {0,  b / 2, -t / 2, h};
Point(3) = {0,  b / 2,  t / 2, h};
Point(4) = {0, -b / 2,  t / 2, h};
Line(1) = {1, 2};
Line(2) = {2, 3};
Line(3) = {3, 4};
Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};

// Extrude without layers: the volume is meshed unstructured. out[0] is the face at x = L, out[1] the volume.
out[] = Extrude {L, 0, 0} { Surface{1}; };

Physical Surface("clamp", 1) = {1};
Physical Surface("tip", 2) = {out[0]};
Physical Volume("beam", 10) = {out[1]};

Mesh.Optimize = 1;
