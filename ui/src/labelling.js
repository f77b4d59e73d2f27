// The PlanIt labelling page (chapter 3's site, docs/planit.md): a contributor picks a
// trajectory drawn in its room (each segment numbered and coloured), marks every segment bad,
// neutral or good, and sends it; the server stores it as a `label` KB document that the
// PlanIt learner reads. Opened by the header's "Label" button or the URL hash #label.

import * as api from "./api.js";
import { h } from "./dom.js";

const STYLE = `
#labelling { position: absolute; inset: 8px; overflow: auto; background: #fff; border: 1px solid #d0d7de;
  border-radius: 6px; padding: 10px 14px 16px; box-shadow: 0 4px 14px rgba(0,0,0,.12); z-index: 6; font-size: 13px;
  display: grid; grid-template-columns: 260px 1fr; gap: 8px 18px; align-content: start; }
#labelling header { grid-column: 1 / -1; display: flex; gap: 10px; align-items: center; }
#labelling ul { list-style: none; padding: 0; margin: 0; }
#labelling li button { width: 100%; text-align: left; margin: 2px 0; }
#labelling li.done button { color: #1a7f37; }
#labelling li.current button { font-weight: 600; }
#label-image { max-width: 100%; max-height: 60vh; border: 1px solid #d0d7de; }
#label-segments .seg { display: flex; gap: 6px; align-items: center; margin: 4px 0; }
#label-segments .seg i { display: inline-block; width: 14px; height: 14px; border-radius: 50%; }
#label-segments button[aria-pressed="true"] { outline: 2px solid #1769aa; font-weight: 600; }
#label-segments button[data-label="bad"][aria-pressed="true"] { background: #ffd7d5; }
#label-segments button[data-label="good"][aria-pressed="true"] { background: #d2f4d3; }
`;
// The colours learners/planit/render.py gives the numbered segments.
const COLOURS = ["#e41a1c", "#377eb8", "#4daf4a", "#984ea3", "#ff7f00"];

export class LabellingPage {
  constructor(app) {
    this.app = app;
    this.root = null;
    this.tasks = [];
    this.current = null; // the task being labelled
    this.choice = []; // one label per segment (null: not chosen yet)
    this.words = ["bad", "neutral", "good"];
    const style = document.createElement("style");
    style.textContent = STYLE;
    document.head.append(style);
    const button = h("button", { type: "button", id: "label-button",
      title: "Label trajectories for PlanIt (bad / neutral / good per segment)", onclick: () => this.toggle() }, "Label");
    const key = document.getElementById("key-button");
    if (key) key.before(button);
    if (location.hash === "#label") this.toggle();
  }

  get shown() {
    return Boolean(this.root && !this.root.hidden);
  }

  toggle() {
    if (this.shown) {
      this.root.hidden = true;
      return;
    }
    if (!this.root) {
      this.root = h("section", { id: "labelling", "aria-label": "label trajectories" });
      document.getElementById("stage").append(this.root);
    }
    this.root.hidden = false;
    this.load();
  }

  async load() {
    let problem = null;
    try {
      const data = await api.labelTasks(200);
      this.tasks = data.tasks || [];
      this.words = data.labels || this.words;
    } catch (e) {
      problem = e.message;
    }
    this.contributor = h("input", { id: "label-contributor", type: "text", placeholder: "your name",
      "aria-label": "contributor", value: this.contributor ? this.contributor.value : "" });
    this.list = h("ul", { id: "label-tasks" });
    this.work = h("div", { id: "label-work" });
    this.root.replaceChildren(
      h("header", {}, h("strong", { text: "Label trajectories" }),
        h("span.muted", { text: "mark each numbered segment: would you want a robot to move there?" }),
        this.contributor,
        h("button", { type: "button", id: "label-close", onclick: () => this.toggle() }, "Close")),
      h("div", {}, problem ? h("div.msg.err", { role: "alert", text: problem }) : "",
        this.tasks.length ? this.list
          : h("div.muted", { id: "label-none", text: "no trajectories to label: publish some with `robobrain plan labelling`" })),
      this.work,
    );
    this._renderList();
    if (this.tasks.length) this.open(this.tasks[0]);
    document.body.dataset.labelling = String(Date.now());
  }

  _renderList() {
    this.list.replaceChildren(...this.tasks.map((t) => h(
      `li${t === this.current ? ".current" : ""}${t.done ? ".done" : ""}`,
      { dataset: { trajectory: t.trajectory } },
      h("button", { type: "button", onclick: () => this.open(t) },
        `${t.done ? "✓ " : ""}${t.name || t.trajectory}`))));
  }

  open(task) {
    this.current = task;
    this.choice = new Array(task.segments).fill(null);
    this.send = h("button.primary", { type: "button", id: "label-submit", disabled: true,
      onclick: () => this.submit() }, "Send labels");
    this.msg = h("div", { id: "label-msg", role: "status" });
    const rows = [];
    for (let i = 0; i < task.segments; i += 1) {
      rows.push(h("div.seg", { dataset: { segment: String(i) } },
        h("i", { style: `background:${COLOURS[i % COLOURS.length]}` }),
        h("span", { text: `segment ${i + 1}` }),
        ...this.words.map((w) => h("button", { type: "button", "aria-pressed": "false",
          dataset: { segment: String(i), label: w }, onclick: (ev) => this.choose(i, w, ev.currentTarget) }, w))));
    }
    const img = task.image ? h("img", { id: "label-image", alt: `trajectory in ${task.scene}`,
      src: api.mediaUrl(task.image), dataset: { shows: "still" } }) : null;
    const play = img && task.animation ? h("button", { type: "button", id: "label-play",
      title: "Watch a robot move along the trajectory", onclick: () => {
        const still = img.dataset.shows === "still";
        img.src = api.mediaUrl(still ? task.animation : task.image);
        img.dataset.shows = still ? "animation" : "still";
        play.textContent = still ? "Still" : "Play";
      } }, "Play") : "";
    this.work.replaceChildren(
      h("div.mono.muted", { id: "label-trajectory", text: task.trajectory }),
      img || "", h("div", {}, play),
      h("div", { id: "label-segments" }, rows),
      this.send, this.msg);
    this._renderList();
  }

  choose(i, word, btn) {
    this.choice[i] = word;
    for (const b of btn.parentElement.querySelectorAll("button")) b.setAttribute("aria-pressed", String(b === btn));
    this.send.disabled = this.choice.some((c) => c === null);
  }

  async submit() {
    const task = this.current;
    this.send.disabled = true;
    try {
      const out = await api.postLabel(task.trajectory, this.choice, this.contributor.value.trim());
      task.done = true;
      this.msg.className = "msg ok";
      this.msg.textContent = `stored (${out.status}) as ${out.id.slice(0, 12)} by ${out.contributor}`;
      this.msg.dataset.id = out.id;
      this.msg.dataset.status = out.status;
      this._renderList();
    } catch (e) {
      this.msg.className = "msg err";
      this.msg.textContent = e.message;
      this.send.disabled = false;
    }
  }
}
