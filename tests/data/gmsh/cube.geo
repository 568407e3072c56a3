// Unit cube [0, 1]^3 in tetrahedra, one physical surface per face (named as the sides of
// mesh::cuboid: left/right normal to x, front/back normal to y, bottom/top normal to z) and
// the physical volume "fluid". OpenCASCADE numbers the faces of a box x = 0, x = 1, y = 0,
// y = 1, z = 0, z = 1.
// Regenerate: gmsh -3 -format msh41 cube.geo -o cube.msh
//             gmsh -3 -format msh41 -bin cube.geo -o cube_binary.msh
SetFactory("OpenCASCADE");
Box(1) = {0, 0, 0, 1, 1, 1};
Mesh.CharacteristicLengthMax = 0.5;
Physical Surface("left") = {1};
Physical Surface("right") = {2};
Physical Surface("front") = {3};
Physical Surface("back") = {4};
Physical Surface("bottom") = {5};
Physical Surface("top") = {6};
Physical Volume("fluid") = {1};
