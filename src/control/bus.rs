//! The message bus: a message robot j sends at tick k is read by its graph neighbours at tick
//! k + 1 + d (d = `graph.delay_ticks`; with d = 0 every agent reads the previous tick's
//! messages, Jacobi style). Each (message, receiver) pair is lost with the scene's
//! probability, drawn from the scene's seed by [`message_lost`] (the same draw an agent in its
//! own process makes).

use std::collections::VecDeque;

use super::agent::Message;
use super::graph::{Graph, RobotId};
use crate::seeds::message_lost;

pub struct Bus {
    graph: Graph,
    delay: usize,
    loss: f64,
    seed: u64,
    /// Ticks exchanged so far (the sending tick of the next exchange).
    tick: u64,
    /// Per past tick, per receiver, the messages that survived; oldest first.
    in_flight: VecDeque<Vec<Vec<Message>>>,
    /// Messages to read at the current tick, per receiver.
    inboxes: Vec<Vec<Message>>,
    /// Emptied per-receiver lists, reused so that a tick's exchange allocates nothing.
    spare: Vec<Vec<Vec<Message>>>,
    /// Messages lost so far.
    pub lost: u64,
    /// Messages delivered so far.
    pub delivered: u64,
}

impl Bus {
    pub fn new(graph: Graph, delay_ticks: usize, loss_probability: f64, seed: u64) -> Bus {
        let n = graph.n;
        Bus {
            graph,
            delay: delay_ticks,
            loss: loss_probability,
            seed,
            tick: 0,
            in_flight: VecDeque::new(),
            inboxes: vec![vec![]; n],
            spare: Vec::new(),
            lost: 0,
            delivered: 0,
        }
    }

    /// Messages `robot` reads this tick.
    pub fn inbox(&self, robot: impl Into<RobotId>) -> &[Message] {
        &self.inboxes[robot.into().0]
    }

    /// Sends every robot's message of this tick (`outgoing[j]` is robot j's) and moves the clock
    /// on by one tick. The bus stamps each message with its sender: what an agent writes in
    /// `from` is not trusted.
    pub fn exchange(&mut self, outgoing: &[Message]) {
        let mut per_receiver = self
            .spare
            .pop()
            .unwrap_or_else(|| vec![vec![]; self.graph.n]);
        per_receiver.iter_mut().for_each(Vec::clear);
        for (j, msg) in outgoing.iter().enumerate() {
            for &i in &self.graph.neighbours[j] {
                if message_lost(self.seed, j, i, self.tick, self.loss) {
                    self.lost += 1;
                    continue;
                }
                let mut m = msg.clone();
                m.from = RobotId(j);
                per_receiver[i].push(m);
            }
        }
        self.tick += 1;
        self.in_flight.push_back(per_receiver);
        if self.in_flight.len() > self.delay {
            let arrived = self.in_flight.pop_front().unwrap_or_default();
            self.spare
                .push(std::mem::replace(&mut self.inboxes, arrived));
            self.delivered += self.inboxes.iter().map(|v| v.len() as u64).sum::<u64>();
        } else {
            self.inboxes.iter_mut().for_each(Vec::clear);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Iso3, Vec6};

    fn msg(from: usize, tick: u64) -> Message {
        Message {
            from: RobotId(from),
            sent_tick: tick,
            pose: Iso3::identity(),
            twist: Vec6::zeros(),
            human_wrench: None,
            consensus_first_stage: None,
            chi_v: None,
            chi_valid_tick: 0,
            wrench_sums: Default::default(),
            payload: vec![],
        }
    }

    #[test]
    fn messages_follow_edges_and_arrive_after_the_delay() {
        let g = Graph::new(3, &[(0, 1), (1, 2)]);
        for delay in [0usize, 1, 5] {
            let mut bus = Bus::new(g.clone(), delay, 0.0, 1);
            for tick in 0..10u64 {
                // What is read at `tick` was sent at tick − 1 − delay.
                for i in 0..3 {
                    for m in bus.inbox(i) {
                        assert_eq!(m.sent_tick + 1 + delay as u64, tick);
                        assert!(g.neighbours[i].contains(&m.from.0), "{} -> {i}", m.from.0);
                    }
                    let expect = if tick > delay as u64 {
                        g.neighbours[i].len()
                    } else {
                        0
                    };
                    assert_eq!(
                        bus.inbox(i).len(),
                        expect,
                        "delay {delay} tick {tick} robot {i}"
                    );
                }
                let out: Vec<Message> = (0..3).map(|j| msg(j, tick)).collect();
                bus.exchange(&out);
            }
        }
    }

    /// A message that claims another sender reaches the real sender's neighbours, stamped
    /// with the real sender.
    #[test]
    fn the_bus_stamps_the_sender() {
        let g = Graph::new(3, &[(0, 1), (1, 2)]);
        let mut bus = Bus::new(g, 0, 0.0, 1);
        // Robot 0 claims to be robot 2; robot 2 claims to be robot 0.
        let out = vec![msg(2, 0), msg(1, 0), msg(0, 0)];
        bus.exchange(&out);
        let from = |i: usize| -> Vec<usize> { bus.inbox(i).iter().map(|m| m.from.0).collect() };
        assert_eq!(from(0), vec![1]);
        assert_eq!(from(1), vec![0, 2]);
        assert_eq!(from(2), vec![1]);
    }

    #[test]
    fn loss_rate_matches_the_probability() {
        let g = Graph::new(3, &[(0, 1), (1, 2)]);
        let mut bus = Bus::new(g, 0, 0.1, 7);
        for tick in 0..10_000u64 {
            let out: Vec<Message> = (0..3).map(|j| msg(j, tick)).collect();
            bus.exchange(&out);
        }
        let rate = bus.lost as f64 / (bus.lost + bus.delivered) as f64;
        println!("loss rate {rate:.4} (expected 0.1 ± 0.01)");
        assert!((rate - 0.1).abs() < 0.01);
    }
}
