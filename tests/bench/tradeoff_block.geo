// A large elastic block for the speed/accuracy sweep (tests/bench/tradeoff.py): the flat-punch reference and the
// mesh-resolution / scaling series.
//
//   gmsh -3 tradeoff_block.geo -setnumber h 0.0025 -format msh22 -o block.msh -v 0
//
// W x W x H = 0.3 x 0.3 x 0.15 m, top face at z = 0 centred on the z axis, bottom at z = -H (to be fixed). The
// element size is h within 2 cm of the top centre (where the punch of radius 1 cm presses and the probe slides),
// then grows by 0.25 per unit distance, capped at hmax: the block is 15 punch radii wide on each side and 15 deep
// (so that it is "much larger than a"), while the node count is set by h.
DefineConstant[ h = {0.0025, Min 0.0002, Max 0.05, Name "Parameters/fine size h (m)"} ];
DefineConstant[ hmax = {0.03, Min 0.001, Max 0.1, Name "Parameters/coarse size (m)"} ];
SetFactory("OpenCASCADE");
W = 0.3;
H = 0.15;
Box(1) = {-W / 2, -W / 2, -H, W, W, H};

Field[1] = MathEval;
Field[1].F = Sprintf("Min(%g, %g + 0.25 * Max(0, Sqrt(x * x + y * y + z * z) - 0.02))", hmax, h);
Background Field = 1;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.Optimize = 1;

Physical Volume("block", 10) = {1};
