"""Learning omega from rankings: rankings to sub-segment comparisons (`ranking`, `segments`),
the Bradley-Terry MAP fit (`learner`, `objective`, `optimisation`, `posterior`, `refine`), the
simulated user (`oracle`, `synthetic`) and the trajectories it reads (`trajectories`). May
import `rollout`, `task` and the layers below them."""
