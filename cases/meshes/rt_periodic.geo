// Rayleigh-Taylor tank: the rectangle [0,1] x [0,4], periodic in x, unstructured
// (Frontal-Delaunay) with a uniform size h. The default h gives about as many triangles as
// the 30 x 120 crossed structured mesh (14 400 cells): with Gmsh 4.8.4, h = 0.0255 gives
// 14 512 triangles and 7 454 nodes (h = 0.0235 would give 17 136). The mesh is not committed.
// Regenerate (from the repository root; Debian package gmsh, 4.8.4):
//   gmsh -2 cases/meshes/rt_periodic.geo -format msh41 -o /tmp/rt_periodic.msh
// (another size: add -setnumber h 0.03)
DefineConstant[ h = {0.0255, Name "h"} ];
Mesh.MshFileVersion = 4.1;
Mesh.Algorithm = 6;
Point(1) = {0, 0, 0, h};
Point(2) = {1, 0, 0, h};
Point(3) = {1, 4, 0, h};
Point(4) = {0, 4, 0, h};
Line(1) = {1, 2}; // bottom
Line(2) = {2, 3}; // right
Line(3) = {4, 3}; // top
Line(4) = {1, 4}; // left (runs in +y like the right side, so that the translation maps it)
Curve Loop(1) = {1, 2, -3, -4};
Plane Surface(1) = {1};
Periodic Curve {2} = {4} Translate {1, 0, 0};
Physical Curve("bottom") = {1};
Physical Curve("right") = {2};
Physical Curve("top") = {3};
Physical Curve("left") = {4};
Physical Surface("fluid") = {1};
