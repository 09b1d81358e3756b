# The thesis's toolbox domain (Böpple 2017, ch. 3) written in rai's FOL_World syntax,
# the way the thesis's C++ code read it. `relplan import-rai` must turn it into a domain
# that simulates exactly like domains/toolbox.rules.

Include = 'toolbox-keywords.g'     # QUIT, WAIT, Terminate (a separate file, as in rai)
Include = 'data/missing-file.g'    # rai projects often include files that are not shipped

FOL_World{
  hasWait=true
  gamma = 1.
  stepCost = 1.
  timeCost = 0.
  deadEndCost = 100.
  maxHorizon = 100
}

## basic predicates
agent
object
busy       # involved in an ongoing activity
free       # the arm's hand is free
held       # some arm holds the object
grasped    # arm X holds object Y
hasscrew   # arm X holds a screw
fixed      # the two objects are screwed together

## activities
grasping
graspingscrew
releasing
fixing

## constants
A1
A2
A3
Handle
Long1
Long2

## initial state
START_STATE {
(agent A1), (free A1), (agent A2), (free A2), (agent A3), (free A3),
(object Handle), (object Long1), (object Long2)
}

### Termination rule: the goal
Rule {
  { (fixed Handle Long1) (fixed Handle Long2) }
  { (QUIT) }
}

### No arm can put a screw down: two screws in hand is a dead end (relplan extension)
Rule two_screws {
  X, Y
  { (agent X) (agent Y) (hasscrew X) (hasscrew Y) }
  { (DEAD_END) }
}

### RULES

DecisionRule activate_grasping {
  X, Y
  { (agent X) (object Y) (grasping X Y)! (free X) (held Y)! (busy X)! (busy Y)! }
  { (grasping X Y)=1.0 (busy X) (busy Y) }
}

Rule terminate_grasping {
  X, Y
  { (Terminate grasping X Y) }
  { (Terminate grasping X Y)! (grasping X Y)! (grasped X Y) (free X)! (held Y) (busy X)! (busy Y)! }
  { (Terminate grasping X Y)! (grasping X Y)! (busy X)! (busy Y)! }   # the grasp failed
  p=[.9 .1]
}

DecisionRule activate_graspingscrew {
  X
  { (agent X) (graspingscrew X)! (free X) (busy X)! }
  { (graspingscrew X)=1.0 (busy X) }
}

Rule terminate_graspingscrew {
  X
  { (Terminate graspingscrew X) }
  { (Terminate graspingscrew X)! (graspingscrew X)! (hasscrew X) (free X)! (busy X)! }
}

DecisionRule activate_releasing {
  X, Y
  { (agent X) (object Y) (releasing X Y)! (grasped X Y) (busy X)! (busy Y)! }
  { (releasing X Y)=1.0 (busy X) (busy Y) }
}

Rule terminate_releasing {
  X, Y
  { (Terminate releasing X Y) }
  { (Terminate releasing X Y)! (releasing X Y)! (grasped X Y)! (free X) (held Y)! (busy X)! (busy Y)! }
}

DecisionRule activate_fixing {
  X, Y, Z
  { (agent X) (object Y) (object Z) (fixing X Y Z)! (hasscrew X) (held Y) (held Z) (fixed Y Z)! (busy X)! (busy Y)! (busy Z)! }
  { (fixing X Y Z)=1.0 (busy X) (busy Y) (busy Z) }
}

Rule terminate_fixing {
  X, Y, Z
  { (Terminate fixing X Y Z) }
  { (Terminate fixing X Y Z)! (fixing X Y Z)! (fixed Y Z) (fixed Z Y) (hasscrew X)! (free X) (busy X)! (busy Y)! (busy Z)! }
}
