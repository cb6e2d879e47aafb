// Image rows: click zooms (fit -> 1x -> 2x -> 4x -> 8x -> fit, integer scales drawn
// pixelated), drag pans; every viewer of a row shares one zoom and pan. "A/B" swaps a
// backend's image with the ground truth's.
(function () {
  "use strict";
  var STEPS = [1, 2, 4, 8];
  function setupRow(row) {
    var viewers = Array.prototype.slice.call(row.querySelectorAll(".viewer"));
    if (!viewers.length) return;
    var st = { s: 0, cx: 0.5, cy: 0.5 };          // s = 0: fit; else integer scale
    function fitScale(v) {
      var f = +v.dataset.box / +v.dataset.w;      // the box: also right inside a closed <details>
      return f >= 1 ? Math.floor(f) : f;           // never a fractional upscale
    }
    function apply() {
      viewers.forEach(function (v) {
        var img = v.querySelector("img"), W = +v.dataset.w, H = +v.dataset.h;
        var bw = +v.dataset.box, bh = bw * H / W, s = st.s || fitScale(v);
        var x = st.s ? bw / 2 - st.cx * W * s : (bw - W * s) / 2;
        var y = st.s ? bh / 2 - st.cy * H * s : (bh - H * s) / 2;
        img.style.width = W * s + "px";
        img.style.height = H * s + "px";
        img.style.transform = "translate(" + x + "px," + y + "px)";
        img.classList.toggle("pixelated", s >= 1);
        v.dataset.scale = st.s ? st.s + "x" : "fit";
        v.querySelector(".zoom").textContent = st.s ? st.s + "\u00d7" :
          "fit " + Math.round(100 * s) + "%";
      });
    }
    var drag = null, dragged = false;   // dragged: the mouseup ended a pan, not a click
    viewers.forEach(function (v) {
      v.addEventListener("mousedown", function (e) {
        drag = { x: e.clientX, y: e.clientY, cx: st.cx, cy: st.cy, moved: false };
        dragged = false;
        e.preventDefault();
      });
      v.addEventListener("mousemove", function (e) {
        if (!drag || !st.s) return;
        var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
        if (Math.abs(dx) + Math.abs(dy) > 3) drag.moved = true;
        st.cx = drag.cx - dx / (+v.dataset.w * st.s);
        st.cy = drag.cy - dy / (+v.dataset.h * st.s);
        apply();
      });
      v.addEventListener("click", function (e) {
        if (dragged) { dragged = false; return; }
        var img = v.querySelector("img");
        var ir = img.getBoundingClientRect();   // zoom in on the clicked pixel
        st.cx = Math.min(1, Math.max(0, (e.clientX - ir.left) / ir.width));
        st.cy = Math.min(1, Math.max(0, (e.clientY - ir.top) / ir.height));
        var cur = st.s || fitScale(v), next = 0;
        for (var i = 0; i < STEPS.length; i++) {
          if (STEPS[i] > cur) { next = STEPS[i]; break; }
        }
        st.s = next;
        apply();
      });
    });
    document.addEventListener("mouseup", function () {
      dragged = !!(drag && drag.moved);
      drag = null;
    });
    row.querySelectorAll("button.ab").forEach(function (b) {
      b.addEventListener("click", function () {
        var img = row.querySelector(".viewer.main img");
        var gt = document.getElementById(b.dataset.gt);
        if (!img.dataset.own) img.dataset.own = img.src;
        var showingGt = img.dataset.showing === "gt";
        img.src = showingGt ? img.dataset.own : gt.src;
        img.dataset.showing = showingGt ? "own" : "gt";
        b.textContent = showingGt ? "A/B: showing " + b.dataset.name + " (click: GT)" :
          "A/B: showing ground truth (click: " + b.dataset.name + ")";
      });
    });
    apply();
  }
  document.querySelectorAll(".imgrow").forEach(setupRow);
})();
