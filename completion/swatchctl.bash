# bash completion for swatchctl(1): options, commands, command options (-h/--help for every
# command), light numbers and, for `show`, `note`, `tag` and `rm`, the ids of the daemon's scans (asked of the
# daemon, when it answers quickly).

_swatchctl_scan_ids()
{
	# the socket given on the line so far, else the default
	local sock=() i
	for ((i = 1; i < COMP_CWORD; i++)); do
		if [[ ${COMP_WORDS[i]} == -s || ${COMP_WORDS[i]} == --socket ]]; then
			sock=(-s "${COMP_WORDS[i + 1]}")
		fi
	done
	timeout 2 swatchctl "${sock[@]}" --json scans 2>/dev/null |
		grep -o '"scan": *"[^"]*"' | sed 's/.*"\([^"]*\)"$/\1/'
}

_swatchctl()
{
	local cur prev words cword
	if declare -F _init_completion >/dev/null; then
		_init_completion || return
	else
		cur=${COMP_WORDS[COMP_CWORD]}
		prev=${COMP_WORDS[COMP_CWORD - 1]}
		words=("${COMP_WORDS[@]}")
		cword=$COMP_CWORD
	fi

	local commands="status scan calibrate cancel continue lights live test-shot scans show note tag resolve rm watch version config raw"

	if [[ $prev == -s || $prev == --socket ]]; then
		compopt -o filenames 2>/dev/null
		COMPREPLY=($(compgen -f -- "$cur"))
		return
	fi

	# the command, if one was typed before the current word
	local cmd="" i
	for ((i = 1; i < cword; i++)); do
		case ${words[i]} in
		-s | --socket) ((i++)) ;;
		-*) ;;
		*)
			cmd=${words[i]}
			break
			;;
		esac
	done

	if [[ -z $cmd ]]; then
		if [[ $cur == -* ]]; then
			COMPREPLY=($(compgen -W "-s --socket -j --json -h --help" -- "$cur"))
		else
			COMPREPLY=($(compgen -W "$commands" -- "$cur"))
		fi
		return
	fi

	# every command takes -h/--help
	if [[ $cur == -* && $cmd != scan && $cmd != calibrate && $cmd != scans && $cmd != tag && $cmd != resolve && $cmd != test-shot && $cmd != live ]]; then
		COMPREPLY=($(compgen -W "-h --help" -- "$cur"))
		return
	fi

	case $cmd in
	scan)
		if [[ $prev == --label ]]; then
			COMPREPLY=()
		else
			COMPREPLY=($(compgen -W "--label --perforated --wait -h --help" -- "$cur"))
		fi
		;;
	calibrate)
		COMPREPLY=($(compgen -W "--wait -h --help" -- "$cur"))
		;;
	scans)
		case $prev in
		--status) COMPREPLY=($(compgen -W "done failed cancelled interrupted capturing solving" -- "$cur")) ;;
		--label | --since | --tag) COMPREPLY=() ;;
		*) COMPREPLY=($(compgen -W "--label --since --status --tag -h --help" -- "$cur")) ;;
		esac
		;;
	tag)
		if [[ $cur == -* ]]; then
			COMPREPLY=($(compgen -W "--remove -h --help" -- "$cur"))
		elif ((i == cword - 1)); then
			COMPREPLY=($(compgen -W "$(_swatchctl_scan_ids)" -- "$cur"))
		fi
		;;
	live)
		case $prev in
		-o | --file)
			compopt -o filenames 2>/dev/null
			COMPREPLY=($(compgen -f -- "$cur"))
			;;
		--frames) COMPREPLY=() ;;
		*) COMPREPLY=($(compgen -W "-o --file --frames -h --help" -- "$cur")) ;;
		esac
		;;
	test-shot)
		if [[ $prev == --light ]]; then
			COMPREPLY=($(compgen -W "0 1 2 3 4 5" -- "$cur"))
		else
			COMPREPLY=($(compgen -W "--light -h --help" -- "$cur"))
		fi
		;;
	resolve)
		case $prev in
		--shadow | --saturation | --sigma | --tile-mm) COMPREPLY=() ;;
		*)
			if [[ $cur == -* ]]; then
				COMPREPLY=($(compgen -W "--wait --shadow --saturation --sigma --tile-mm --no-flatten --no-flatten-albedo --no-tile --no-preview -h --help" -- "$cur"))
			elif ((i == cword - 1)); then
				COMPREPLY=($(compgen -W "$(_swatchctl_scan_ids)" -- "$cur"))
			fi
			;;
		esac
		;;
	note | rm)
		if ((i == cword - 1)); then
			COMPREPLY=($(compgen -W "$(_swatchctl_scan_ids)" -- "$cur"))
		fi
		;;
	lights)
		if ((i == cword - 1)); then
			COMPREPLY=($(compgen -W "off 0 1 2 3 4 5" -- "$cur"))
		fi
		;;
	show)
		if ((i == cword - 1)); then
			COMPREPLY=($(compgen -W "$(_swatchctl_scan_ids)" -- "$cur"))
		fi
		;;
	*)
		COMPREPLY=()
		;;
	esac
}

complete -F _swatchctl swatchctl
