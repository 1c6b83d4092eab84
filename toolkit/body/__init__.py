"""The adaptable human body model of Sect. 5: skeleton, segment templates, B-spline FFD, posing."""
