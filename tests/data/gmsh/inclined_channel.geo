// Half channel rotated by 30 degrees counter-clockwise about the origin. Unrotated, it is the
// rectangle x in [0, 2], y in [0, 0.5]: y = 0 is the channel axis, y = 0.5 the wall, x = 0 the
// inlet and x = 2 the outlet. The corners are written rotated: (x, y) -> (c x - s y, s x + c y).
// Regenerate (from tests/data/gmsh/; Debian package gmsh, 4.8.4):
//   gmsh -2 inclined_channel.geo -format msh41 -o inclined_channel.msh
DefineConstant[ h = {0.125, Name "h"} ];
Mesh.MshFileVersion = 4.1;
Mesh.Algorithm = 6;
c = Cos(Pi / 6);
s = Sin(Pi / 6);
L = 2;   // length
H = 0.5; // half width
Point(1) = {0, 0, 0, h};                       // (0, 0)
Point(2) = {c * L, s * L, 0, h};               // (L, 0)
Point(3) = {c * L - s * H, s * L + c * H, 0, h}; // (L, H)
Point(4) = {-s * H, c * H, 0, h};              // (0, H)
Line(1) = {1, 2}; // axis
Line(2) = {2, 3}; // outlet
Line(3) = {3, 4}; // wall
Line(4) = {4, 1}; // inlet
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
Physical Curve("axis") = {1};
Physical Curve("outlet") = {2};
Physical Curve("wall") = {3};
Physical Curve("inlet") = {4};
Physical Surface("fluid") = {1};
