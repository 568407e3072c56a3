// Unit cube [0, 1]^3 in tetrahedra, periodic in x and y: the right face is the copy of the
// left one and the back face the copy of the front one (Gmsh `Periodic Surface`); faces and
// volume named as in cube.geo.
// Regenerate: gmsh -3 -format msh41 cube_periodic.geo -o cube_periodic.msh
//             gmsh -3 -format msh41 -bin cube_periodic.geo -o cube_periodic_binary.msh
SetFactory("OpenCASCADE");
Box(1) = {0, 0, 0, 1, 1, 1};
Mesh.CharacteristicLengthMax = 0.5;
Periodic Surface {2} = {1} Translate {1, 0, 0};
Periodic Surface {4} = {3} Translate {0, 1, 0};
Physical Surface("left") = {1};
Physical Surface("right") = {2};
Physical Surface("front") = {3};
Physical Surface("back") = {4};
Physical Surface("bottom") = {5};
Physical Surface("top") = {6};
Physical Volume("fluid") = {1};
