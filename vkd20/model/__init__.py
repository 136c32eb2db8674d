"""The model: the d20 and a user's mesh (OBJ, glTF), its material, normals and tangent frames."""
