// Unit square [0,1]^2, periodic in x and in y (unstructured, Frontal-Delaunay), for the
// convergence study of the pulse case. The mesh size is the parameter h.
// Regenerate (from tests/data/gmsh/; Debian package gmsh, 4.8.4):
//   gmsh -2 pulse_periodic.geo -setnumber h 0.125   -format msh41 -o pulse_periodic_1.msh
//   gmsh -2 pulse_periodic.geo -setnumber h 0.0625  -format msh41 -o pulse_periodic_2.msh
//   gmsh -2 pulse_periodic.geo -setnumber h 0.03125 -format msh41 -o pulse_periodic_3.msh
DefineConstant[ h = {0.125, Name "h"} ];
Mesh.MshFileVersion = 4.1;
Mesh.Algorithm = 6;
Point(1) = {0, 0, 0, h};
Point(2) = {1, 0, 0, h};
Point(3) = {1, 1, 0, h};
Point(4) = {0, 1, 0, h};
// bottom and top both run in +x, left and right both in +y, so that each periodic pair has
// the same orientation and the translation maps one onto the other directly
Line(1) = {1, 2}; // bottom
Line(2) = {2, 3}; // right
Line(3) = {4, 3}; // top
Line(4) = {1, 4}; // left
Curve Loop(1) = {1, 2, -3, -4};
Plane Surface(1) = {1};
Periodic Curve {2} = {4} Translate {1, 0, 0};
Periodic Curve {3} = {1} Translate {0, 1, 0};
Physical Curve("bottom") = {1};
Physical Curve("right") = {2};
Physical Curve("top") = {3};
Physical Curve("left") = {4};
Physical Surface("fluid") = {1};
