// What the page holds: the session on screen, its round, the candidates and their order.

export const MAX_DESCRIPTION = 500;
export const RECENT_KEY = "gaitpref.recent", OWNED_KEY = "gaitpref.owned", RECENT_MAX = 8;
export const POLL_MS = 1000; // a reloaded page asks this often how a session's running request goes

export const state = {
  session: null, description: "", history: null, // the session's rounds, as the server has them
  round: 0, latest: 0, candidates: [], order: [], tie: new Set(), touched: false,
  result: null, busy: false, gen: 0, // gen: bumped by each navigation; stale answers are dropped
};
