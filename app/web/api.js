// Requests to the service's public endpoints (with the API token when the service wants one), and DOM helpers.
// Every string from the service reaches the page as text (el() or textContent), never as markup:
// nothing here or in the other modules uses innerHTML, insertAdjacentHTML or outerHTML.

export const $ = (id) => document.getElementById(id);

// An element with properties (className, title, …) and children; strings become text nodes.
export function el(tag, props = {}, ...children) {
  const e = Object.assign(document.createElement(tag), props);
  e.append(...children);
  return e;
}

const TOKEN_KEY = "kinserve-token";
let asking = null; // the open token question, shared by every request that needs it

function askToken(refused) {
  asking ??= new Promise((resolve) => {
    const dialog = $("token-dialog");
    $("token-message").textContent = refused
      ? "The service refused this token. Enter it again:"
      : "This service needs an API token (KINSERVE_API_TOKEN):";
    $("token-input").value = "";
    dialog.addEventListener("close", () => {
      asking = null;
      const token = dialog.returnValue === "ok" ? $("token-input").value.trim() : "";
      if (token) sessionStorage.setItem(TOKEN_KEY, token);
      resolve(Boolean(token));
    }, { once: true });
    dialog.showModal();
  });
  return asking;
}

// fetch() with the token; a 401 asks for a token (once for all requests waiting) and tries again.
export async function request(path, init = {}) {
  for (;;) {
    const token = sessionStorage.getItem(TOKEN_KEY);
    const headers = new Headers(init.headers);
    if (token) headers.set("authorization", `Bearer ${token}`);
    const r = await fetch(path, { ...init, headers });
    if (r.status !== 401) return r;
    if (sessionStorage.getItem(TOKEN_KEY) !== token) continue; // a new token arrived meanwhile
    if (!(await askToken(token !== null))) return r; // cancelled: the 401 stands
  }
}

function detailText(detail, status) {
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) { // validation errors: one "field: message (got input)" each
    return detail.map((d) => `${d.field ?? (d.loc || []).join(".")}: ${d.msg}${d.input === undefined ? "" : ` (got ${d.input})`}`).join("; ");
  }
  return detail === undefined ? `HTTP ${status}` : JSON.stringify(detail);
}

// GET without a body, POST with one (JSON, or a FormData as multipart); answers the parsed JSON.
export async function api(path, body) {
  const init = body === undefined ? {}
    : body instanceof FormData ? { method: "POST", body }
    : { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) };
  const r = await request(path, init);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(detailText(data.detail, r.status));
  return data;
}

// Every page of a paged GET (GET /robots): the arrays concatenated, following each answer's
// `Link: <…>; rel="next"` header until the last page.
export async function pages(path) {
  const out = [];
  for (let next = path; next;) {
    const r = await request(next);
    const data = await r.json().catch(() => ({}));
    if (!r.ok) throw new Error(detailText(data.detail, r.status));
    out.push(...data);
    next = /<([^>]*)>;\s*rel="next"/.exec(r.headers.get("link") || "")?.[1];
  }
  return out;
}

// A file the service serves (a URDF, a mesh): its text or bytes.
export async function file(path, kind = "text") {
  const r = await request(path);
  if (!r.ok) throw new Error(`${path}: HTTP ${r.status}`);
  return kind === "text" ? r.text() : r.arrayBuffer();
}

export const showError = (box, err) => box.replaceChildren(el("span", { className: "error" }, err.message));

export const fmt = (x, d = 4) => (x === null || x === undefined ? "—" : Number(x).toFixed(d));
