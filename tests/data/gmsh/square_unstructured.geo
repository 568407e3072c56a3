// Unit square [0,1]^2, not periodic, unstructured (Frontal-Delaunay); the four sides form one
// physical curve "wall". The mesh size is the parameter h.
// Regenerate (from tests/data/gmsh/; Debian package gmsh, 4.8.4):
//   gmsh -2 square_unstructured.geo -setnumber h 0.25    -format msh41 -o square_unstructured_1.msh
//   gmsh -2 square_unstructured.geo -setnumber h 0.125   -format msh41 -o square_unstructured_2.msh
//   gmsh -2 square_unstructured.geo -setnumber h 0.0625  -format msh41 -o square_unstructured_3.msh
//   gmsh -2 square_unstructured.geo -setnumber h 0.03125 -format msh41 -o square_unstructured_4.msh
//   gmsh -2 square_unstructured.geo -setnumber h 0.015625 -format msh41 -o square_unstructured_5.msh
DefineConstant[ h = {0.25, Name "h"} ];
Mesh.MshFileVersion = 4.1;
Mesh.Algorithm = 6;
Point(1) = {0, 0, 0, h};
Point(2) = {1, 0, 0, h};
Point(3) = {1, 1, 0, h};
Point(4) = {0, 1, 0, h};
Line(1) = {1, 2};
Line(2) = {2, 3};
Line(3) = {3, 4};
Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
Physical Curve("wall") = {1, 2, 3, 4};
Physical Surface("fluid") = {1};
