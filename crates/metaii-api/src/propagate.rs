//! `metaii propagate`: one lens to a distance by the planner's method.
