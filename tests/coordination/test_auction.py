"""HQ auctions (SPEC 9; paper Alg. 1 and 3): priority, best bid, sharing, losses, hysteresis."""

import numpy as np
import pytest

from searchtrack.coordination.auction import assign_frontiers, assign_tracks


def table(bids):
    """A bid function from {(agent, task): value}; missing pairs are lost (None). Records calls."""
    calls = []

    def bid(a, k):
        calls.append((a, k))
        return bids.get((a, k))

    bid.calls = calls
    return bid


# ---------------------------------------------------------------------------- track auction


def test_best_bid_wins_a_target():
    bid = table({(0, 7): 1.0, (1, 7): 3.0, (2, 7): 2.0})
    out = assign_tracks([7], {7: [0, 1, 2]}, bid, {}, max_trackers=1)
    assert out == {1: 7}


def test_targets_go_in_priority_order_and_an_agent_wins_at_most_one():
    # Agent 0 bids more for target 2, but target 1 comes first in the queue and agent 0 is the
    # best bidder there; target 2 then goes to agent 1.
    bids = {(0, 1): 5.0, (1, 1): 1.0, (0, 2): 9.0, (1, 2): 4.0}
    out = assign_tracks([1, 2], {1: [0, 1], 2: [0, 1]}, table(bids), {}, max_trackers=1)
    assert out == {0: 1, 1: 2}
    # The other order flips it.
    out = assign_tracks([2, 1], {1: [0, 1], 2: [0, 1]}, table(bids), {}, max_trackers=1)
    assert out == {0: 2, 1: 1}
    # An agent already assigned is not asked again for a later target.
    bid = table(bids)
    assign_tracks([1, 2], {1: [0], 2: [0, 1]}, bid, {}, max_trackers=1)
    assert (0, 2) not in bid.calls


def test_only_the_agents_that_see_a_target_bid_for_it():
    bid = table({(0, 5): 1.0, (1, 5): 10.0})
    out = assign_tracks([5], {5: [0]}, bid, {}, max_trackers=2)
    assert out == {0: 5}
    assert (1, 5) not in bid.calls
    assert assign_tracks([5, 6], {5: [0]}, bid, {}) == {0: 5}  # no bidders: target 6 unassigned


def test_shared_targets_within_the_share_ratio_up_to_max_trackers():
    bids = {(0, 3): 10.0, (1, 3): 9.0, (2, 3): 8.5}
    assert assign_tracks([3], {3: [0, 1, 2]}, table(bids), {}, max_trackers=2, share_ratio=0.8) == {
        0: 3,
        1: 3,
    }
    assert assign_tracks([3], {3: [0, 1, 2]}, table(bids), {}, max_trackers=3, share_ratio=0.8) == {
        0: 3,
        1: 3,
        2: 3,
    }
    # Outside the ratio: 7 < 0.8 × 10, the second bidder does not join.
    bids = {(0, 3): 10.0, (1, 3): 7.0}
    assert assign_tracks([3], {3: [0, 1]}, table(bids), {}, max_trackers=2, share_ratio=0.8) == {
        0: 3
    }
    # Exactly at the ratio joins.
    bids = {(0, 3): 10.0, (1, 3): 8.0}
    assert assign_tracks([3], {3: [0, 1]}, table(bids), {}, max_trackers=2, share_ratio=0.8) == {
        0: 3,
        1: 3,
    }
    # A sharer is used up: it does not bid for the next target.
    bids = {(0, 3): 10.0, (1, 3): 9.0, (1, 4): 5.0, (2, 4): 1.0}
    out = assign_tracks([3, 4], {3: [0, 1], 4: [1, 2]}, table(bids), {}, max_trackers=2)
    assert out == {0: 3, 1: 3, 2: 4}


def test_non_positive_best_bid_is_not_shared():
    bids = {(0, 3): 0.0, (1, 3): 0.0}
    out = assign_tracks([3], {3: [0, 1]}, table(bids), {}, max_trackers=2)
    assert out == {0: 3}  # ties go to the lower agent id


def test_lost_bids_are_skipped():
    bids = {(1, 3): 2.0}  # agent 0's bid never arrives
    out = assign_tracks([3], {3: [0, 1]}, table(bids), {}, max_trackers=1)
    assert out == {1: 3}
    out = assign_tracks([3], {3: [0, 1]}, table({}), {})
    assert out == {}
    # Non-finite bids count as lost.
    bids = {(0, 3): float("nan"), (1, 3): float("inf"), (2, 3): 0.5}
    assert assign_tracks([3], {3: [0, 1, 2]}, table(bids), {}, max_trackers=1) == {2: 3}


def test_hysteresis_keeps_the_current_holder_against_a_slightly_better_bid():
    # Agent 0 holds target 3. A 10 % better bid does not take it (margin 20 %).
    bids = {(0, 3): 10.0, (1, 3): 11.0}
    out = assign_tracks([3], {3: [0, 1]}, table(bids), {0: 3}, hysteresis=0.2, max_trackers=1)
    assert out == {0: 3}
    # Without the current assignment, the better bid wins.
    out = assign_tracks([3], {3: [0, 1]}, table(bids), {}, hysteresis=0.2, max_trackers=1)
    assert out == {1: 3}
    # A much better bid (30 %) takes it.
    bids = {(0, 3): 10.0, (1, 3): 13.0}
    out = assign_tracks([3], {3: [0, 1]}, table(bids), {0: 3}, hysteresis=0.2, max_trackers=1)
    assert out == {1: 3}
    # The bonus is only for the target the agent holds.
    bids = {(0, 4): 10.0, (1, 4): 11.0}
    out = assign_tracks([4], {4: [0, 1]}, table(bids), {0: 3}, hysteresis=0.2, max_trackers=1)
    assert out == {1: 4}


def test_hysteresis_with_negative_bids_still_favours_the_holder():
    bids = {(0, 3): -10.0, (1, 3): -9.0}
    out = assign_tracks([3], {3: [0, 1]}, table(bids), {0: 3}, hysteresis=0.2, max_trackers=1)
    assert out == {0: 3}  # −10 × 0.8 = −8 > −9


# ---------------------------------------------------------------------------- search auction


def goals_xy(*pts):
    return np.array(pts, dtype=float)


def test_distinct_frontiers_for_distinct_agents():
    bids = {(a, g): 1.0 + a for a in range(3) for g in (10, 11, 12)}
    out = assign_frontiers([10, 11, 12], goals_xy((0, 0), (20, 0), (40, 0)), [0, 1, 2], table(bids))
    assert sorted(out) == [0, 1, 2]
    assert sorted(out.values()) == [10, 11, 12]
    # Best bidder first: the first goal goes to agent 2, the next to agent 1.
    assert out == {2: 10, 1: 11, 0: 12}


def test_search_goals_go_in_priority_order():
    # Both agents prefer goal 11, but goal 10 is offered first: its best bidder takes it.
    bids = {(0, 10): 2.0, (1, 10): 1.0, (0, 11): 9.0, (1, 11): 8.0}
    out = assign_frontiers([10, 11], goals_xy((0, 0), (30, 0)), [0, 1], table(bids))
    assert out == {0: 10, 1: 11}
    out = assign_frontiers([11, 10], goals_xy((30, 0), (0, 0)), [0, 1], table(bids))
    assert out == {0: 11, 1: 10}


def test_goals_too_close_to_an_assigned_one_are_skipped():
    bids = {(a, g): 1.0 for a in range(2) for g in (10, 11, 12)}
    xy = goals_xy((0, 0), (2, 0), (10, 0))  # goal 11 is 2 m from goal 10
    bid = table(bids)
    out = assign_frontiers([10, 11, 12], xy, [0, 1], bid, min_spacing_m=3.5)
    assert sorted(out.values()) == [10, 12]
    assert all(g != 11 for _, g in bid.calls)  # never even offered
    # Without the spacing rule, goal 11 is taken.
    out = assign_frontiers([10, 11, 12], xy, [0, 1], table(bids), min_spacing_m=0.0)
    assert sorted(out.values()) == [10, 11]


def test_search_auction_stops_when_no_agent_is_left():
    bids = {(a, g): 1.0 for a in range(2) for g in range(10, 20)}
    bid = table(bids)
    xy = np.column_stack([np.arange(10) * 10.0, np.zeros(10)])
    out = assign_frontiers(list(range(10, 20)), xy, [0, 1], bid)
    assert len(out) == 2
    assert {g for _, g in bid.calls} == {10, 11}  # later goals never auctioned
    assert assign_frontiers([10, 11], xy[:2], [], table(bids)) == {}


def test_search_auction_skips_lost_bids_and_goals_nobody_bid_for():
    bids = {(1, 10): 1.0, (0, 11): 2.0, (1, 11): 5.0}  # agent 0's bid for goal 10 is lost
    out = assign_frontiers([10, 11], goals_xy((0, 0), (20, 0)), [0, 1], table(bids))
    assert out == {1: 10, 0: 11}
    # A goal nobody could bid for is left, and does not block goals near it.
    bids = {(0, 11): 1.0}
    out = assign_frontiers([10, 11], goals_xy((0, 0), (1, 0)), [0], table(bids), min_spacing_m=3.5)
    assert out == {0: 11}


def test_search_hysteresis_for_the_current_goal():
    xy = goals_xy((0, 0), (20, 0))
    # Agent 1 is heading to goal 10; agent 0's bid is 10 % better: agent 1 keeps it.
    bids = {(0, 10): 1.1, (1, 10): 1.0, (0, 11): 0.5, (1, 11): 0.5}
    out = assign_frontiers([10, 11], xy, [0, 1], table(bids), current={1: 10}, hysteresis=0.2)
    assert out == {1: 10, 0: 11}
    out = assign_frontiers([10, 11], xy, [0, 1], table(bids), current={}, hysteresis=0.2)
    assert out == {0: 10, 1: 11}
    # A 50 % better bid takes the goal.
    bids[(0, 10)] = 1.5
    out = assign_frontiers([10, 11], xy, [0, 1], table(bids), current={1: 10}, hysteresis=0.2)
    assert out == {0: 10, 1: 11}


@pytest.mark.parametrize("seed", range(5))
def test_search_auction_is_a_matching_on_random_instances(seed):
    rng = np.random.default_rng(seed)
    n_goals, n_agents = 8, 4
    goals = list(range(100, 100 + n_goals))
    xy = rng.uniform(0, 50, (n_goals, 2))
    vals = rng.uniform(0, 1, (n_agents, n_goals))
    bids = {(a, g): float(vals[a, i]) for a in range(n_agents) for i, g in enumerate(goals)}
    out = assign_frontiers(goals, xy, list(range(n_agents)), table(bids), min_spacing_m=5.0)
    assert len(set(out.values())) == len(out) <= n_agents
    won = [goals.index(g) for g in out.values()]
    d = np.hypot(*(xy[won][:, None] - xy[won][None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 5.0
    # Each goal went to its best bidder among the agents still free when it was offered.
    free = set(range(n_agents))
    for i, g in enumerate(goals):
        winners = [a for a, gg in out.items() if gg == g]
        if winners:
            (a,) = winners
            assert vals[a, i] == max(vals[b, i] for b in free)
            free.discard(a)
