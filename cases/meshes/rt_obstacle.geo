// Rayleigh-Taylor tank with an obstacle: the rectangle [0,1] x [0,4], periodic in x, with a
// circular hole (the cylinder) of diameter 0.3 centred at (0.5, 1.2). Unstructured mesh
// (Frontal-Delaunay), size hb = 0.04 in the bulk and hc = 0.015 on the cylinder, graded by a
// Distance/Threshold field.
// Regenerate (from the repository root; Debian package gmsh, 4.8.4):
//   gmsh -2 cases/meshes/rt_obstacle.geo -format msh41 -o cases/meshes/rt_obstacle.msh
DefineConstant[ hb = {0.04, Name "hb"}, hc = {0.015, Name "hc"} ];
Mesh.MshFileVersion = 4.1;
Mesh.Algorithm = 6;
xc = 0.5;
yc = 1.2;
r = 0.15;
Point(1) = {0, 0, 0, hb};
Point(2) = {1, 0, 0, hb};
Point(3) = {1, 4, 0, hb};
Point(4) = {0, 4, 0, hb};
Line(1) = {1, 2}; // bottom
Line(2) = {2, 3}; // right
Line(3) = {4, 3}; // top
Line(4) = {1, 4}; // left (runs in +y like the right side, so that the translation maps it)
// the cylinder: four quarter arcs (a built-in Circle must span less than Pi)
Point(5) = {xc, yc, 0, hc};
Point(6) = {xc + r, yc, 0, hc};
Point(7) = {xc, yc + r, 0, hc};
Point(8) = {xc - r, yc, 0, hc};
Point(9) = {xc, yc - r, 0, hc};
Circle(5) = {6, 5, 7};
Circle(6) = {7, 5, 8};
Circle(7) = {8, 5, 9};
Circle(8) = {9, 5, 6};
Curve Loop(1) = {1, 2, -3, -4};
Curve Loop(2) = {5, 6, 7, 8};
Plane Surface(1) = {1, 2};
Periodic Curve {2} = {4} Translate {1, 0, 0};
// size: hc on the cylinder, growing linearly to hb at 0.25 from it
Field[1] = Distance;
Field[1].CurvesList = {5, 6, 7, 8};
Field[1].NumPointsPerCurve = 100; // called Sampling from Gmsh 4.9 on
Field[2] = Threshold;
Field[2].InField = 1;
Field[2].SizeMin = hc;
Field[2].SizeMax = hb;
Field[2].DistMin = 0;
Field[2].DistMax = 0.25;
Background Field = 2;
Physical Curve("bottom") = {1};
Physical Curve("right") = {2};
Physical Curve("top") = {3};
Physical Curve("left") = {4};
Physical Curve("cylinder") = {5, 6, 7, 8};
Physical Surface("fluid") = {1};
